"""Seed sets: the evaluation seeds that choose a bundle and the ones that report on it, kept apart.

A figure on a seed that also chose the bundle is biased towards the bundle: among candidates that differ by
chance, the one picked is the one that was lucky there. So a recipe names, for selection and for the report,
the env seeds of each evaluation (`evaluation`: Table I and the per-condition suites, one batch per seed;
`grid`: the robustness grid, one batch per seed; `fall_screen`), every seed explicit, all six sets disjoint.
The bundle carries both (`metadata.json`: `selection_seeds`, `report_seeds`), and the evaluation refuses to
report on any seed its selection saw, whichever suite saw it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

SUITES = ("evaluation", "grid", "fall_screen")
SELECTION_KEY = "selection_seeds"
REPORT_KEY = "report_seeds"


class SeedError(ValueError):
    """A seed set that is malformed, overlaps another, or was seen by the bundle's selection."""


@dataclass(frozen=True)
class SeedSet:
    evaluation: tuple[int, ...]
    grid: tuple[int, ...]
    fall_screen: tuple[int, ...]

    @classmethod
    def from_dict(cls, d: Mapping, where: str) -> "SeedSet":
        if not isinstance(d, Mapping):
            raise SeedError(f"{where}: expected a mapping of {', '.join(SUITES)} to seed lists, got {d!r}")
        unknown = sorted(set(d) - set(SUITES) - {"note"})
        if unknown:
            raise SeedError(f"{where}: unknown key(s) {', '.join(unknown)}; valid: {', '.join(SUITES)}, note")
        lists = {}
        for suite in SUITES:
            seeds = d.get(suite)
            if not isinstance(seeds, list) or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0
                                                      for s in seeds):
                raise SeedError(f"{where}.{suite}: expected a list of seeds (integers >= 0), got {seeds!r}")
            if len(set(seeds)) != len(seeds):
                raise SeedError(f"{where}.{suite}: a seed is listed twice: {seeds}")
            lists[suite] = tuple(seeds)
        return cls(**lists)

    def to_dict(self) -> dict[str, list[int]]:
        return {suite: list(getattr(self, suite)) for suite in SUITES}

    def seeds(self) -> set[int]:
        return {s for suite in SUITES for s in getattr(self, suite)}

    def named(self) -> list[tuple[str, int]]:
        return [(suite, s) for suite in SUITES for s in getattr(self, suite)]


@dataclass(frozen=True)
class RecipeSeeds:
    """A recipe's seeds: selection and report, all six sets disjoint, none empty; the report evaluates on one seed.
    (A bundle's recorded selection history may overlap across suites: it says what was seen, not a plan.)"""

    selection: SeedSet
    report: SeedSet

    @classmethod
    def from_dict(cls, d: Mapping, where: str = "seeds") -> "RecipeSeeds":
        if not isinstance(d, Mapping) or set(d) != {"selection", "report"}:
            raise SeedError(f"{where}: expected exactly the keys selection and report, got {sorted(d or {})}")
        out = cls(SeedSet.from_dict(d["selection"], f"{where}.selection"),
                  SeedSet.from_dict(d["report"], f"{where}.report"))
        named = [(f"selection.{suite}", s) for suite, s in out.selection.named()]
        named += [(f"report.{suite}", s) for suite, s in out.report.named()]
        for i, (a, seed) in enumerate(named):
            for b, other in named[i + 1:]:
                if seed == other:
                    raise SeedError(f"{where}: seed {seed} is in {a} and in {b}; every set must be disjoint")
        for suite in SUITES:
            if not getattr(out.selection, suite) or not getattr(out.report, suite):
                raise SeedError(f"{where}: selection.{suite} and report.{suite} each need at least one seed")
        if len(out.report.evaluation) != 1:
            raise SeedError(f"{where}.report.evaluation: the report is one batch, one seed; got "
                            f"{list(out.report.evaluation)}")
        return out


# The shipped bundles' report seeds (never used before issue 24), and the report of a bundle that records none.
DEFAULT_REPORT = SeedSet(evaluation=(2000,), grid=(2001, 2002, 2003), fall_screen=(2004, 2005, 2006, 2007))


def _fmt(seeds: Iterable[int]) -> str:
    return ", ".join(str(s) for s in sorted(seeds))


def selection_seeds(metadata: Mapping) -> SeedSet | None:
    """The seeds the bundle's selection saw, None when its metadata does not say."""
    d = metadata.get(SELECTION_KEY)
    return None if d is None else SeedSet.from_dict(d, f"{metadata.get('name', 'bundle')} {SELECTION_KEY}")


def report_seeds(metadata: Mapping) -> SeedSet | None:
    """The seeds the bundle's own figures are reported on, None when its metadata does not say."""
    d = metadata.get(REPORT_KEY)
    return None if d is None else SeedSet.from_dict(d, f"{metadata.get('name', 'bundle')} {REPORT_KEY}")


def check_unseen(metadata: Mapping, seeds: Iterable[int], what: str) -> None:
    """Raise SeedError when any of `seeds` (for `what`, e.g. 'the grid') was seen by the bundle's selection."""
    seen = selection_seeds(metadata)
    if seen is None:
        return
    common = sorted(set(seeds) & seen.seeds())
    if common:
        used = "; ".join(f"{suite} {_fmt(getattr(seen, suite))}" for suite in SUITES if getattr(seen, suite))
        raise SeedError(f"{metadata.get('name', 'bundle')}: {what} seed(s) {_fmt(common)} took part in the bundle's "
                        f"selection ({used}); report on seeds it never saw (its {REPORT_KEY})")
