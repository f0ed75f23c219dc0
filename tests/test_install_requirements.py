"""scripts/install_requirements.py: which torch source setup tries next, without a network (pip is faked)."""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("install_requirements", ROOT / "scripts" / "install_requirements.py")
inst = importlib.util.module_from_spec(_spec)
sys.modules["install_requirements"] = inst
_spec.loader.exec_module(inst)

LOCK = "# header\nnumpy==2.4.6\ntorch==2.13.0+cpu\ntqdm==4.70.1\n"
# What pip 25 prints when the pinned local build is on none of its indexes.
NOT_FOUND = (
    "ERROR: Could not find a version that satisfies the requirement torch==2.13.0+cpu (from versions: 2.12.1, 2.13.0)\n"
    "ERROR: No matching distribution found for torch==2.13.0+cpu\n"
)
OFFLINE = (
    "WARNING: Retrying (Retry(total=4...)) after connection broken by 'NewConnectionError(...: Failed to establish "
    "a new connection: [Errno -3] Temporary failure in name resolution')': /whl/cpu/torch/\n" + NOT_FOUND
)
OTHER = "ERROR: No matching distribution found for mujoco==4.0.1\n"


class FakePip:
    """Answers each pip call with the next canned (code, output); records the commands."""

    def __init__(self, *answers: tuple[int, str]) -> None:
        self.answers = list(answers)
        self.commands: list[list[str]] = []
        self.constraints: list[str] = []

    def __call__(self, cmd: list[str]) -> tuple[int, str]:
        self.commands.append(cmd)
        self.constraints.append(Path(cmd[cmd.index("-c") + 1]).read_text())
        return self.answers.pop(0)


@pytest.fixture
def lock(tmp_path: Path) -> Path:
    path = tmp_path / "requirements.lock"
    path.write_text(LOCK)
    return path


def test_the_lock_as_it_is_when_the_configured_indexes_have_the_cpu_build(lock):
    pip = FakePip((0, ""))
    assert inst.install("py", lock, pip, log=lambda _: None) is inst.SOURCES[0]
    assert len(pip.commands) == 1 and "--extra-index-url" not in pip.commands[0]
    assert "torch==2.13.0+cpu" in pip.constraints[0]


def test_the_pytorch_cpu_index_next_when_the_cpu_build_is_missing(lock):
    pip = FakePip((1, NOT_FOUND), (0, ""))
    said = []
    assert inst.install("py", lock, pip, log=said.append) is inst.SOURCES[1]
    assert pip.commands[1][-2:] == ["--extra-index-url", inst.CPU_INDEX_URL]
    assert "torch==2.13.0+cpu" in pip.constraints[1]
    assert "torch==2.13.0+cpu is not available" in said[0] and inst.CPU_INDEX_URL in said[0]


def test_the_registry_default_build_last_with_the_pin_relaxed(lock):
    pip = FakePip((1, NOT_FOUND), (1, OFFLINE), (0, ""))
    assert inst.install("py", lock, pip, log=lambda _: None) is inst.SOURCES[2]
    assert "--extra-index-url" not in pip.commands[2]
    relaxed = pip.constraints[2].splitlines()
    assert "torch==2.13.0" in relaxed and "numpy==2.4.6" in relaxed and "tqdm==4.70.1" in relaxed
    assert not any("+cpu" in line for line in relaxed)


def test_other_failures_stop_at_once(lock):
    pip = FakePip((1, OTHER))
    assert inst.install("py", lock, pip, log=lambda _: None) is None
    assert len(pip.commands) == 1


def test_nothing_left_after_the_last_source(lock):
    pip = FakePip((1, NOT_FOUND), (1, NOT_FOUND), (1, NOT_FOUND))
    assert inst.install("py", lock, pip, log=lambda _: None) is None
    assert len(pip.commands) == 3


def test_no_relaxing_without_a_local_build_pin():
    assert inst.next_source(1, NOT_FOUND, "torch==2.13.0\n") is None
    assert inst.next_source(0, NOT_FOUND, "torch==2.13.0\n") == 1


def test_the_real_lock_pins_a_relaxable_cpu_build():
    text = (ROOT / "requirements.lock").read_text()
    pin = inst.torch_pin(text)
    assert pin is not None and pin.endswith("+cpu")
    assert inst.torch_pin(inst.relaxed_lock(text)) == pin.removesuffix("+cpu")


def test_the_conflict_pip_reports_for_a_missing_cpu_build_moves_on():
    conflict = ("ERROR: Cannot install -r requirements.txt (line 24) and torch==2.13.0 because these package versions "
                "have conflicting dependencies.\nERROR: ResolutionImpossible: for help visit https://pip.pypa.io/\n")
    assert inst.next_source(0, conflict, LOCK) == 1


def _fake_torch_wheel(directory: Path) -> None:
    """A minimal wheel named torch 2.13.0 (public version, no +cpu), as the registry's default build would be."""
    import zipfile

    info = "torch-2.13.0.dist-info"
    files = {
        "torch/__init__.py": "__version__ = '2.13.0'\n",
        f"{info}/METADATA": "Metadata-Version: 2.1\nName: torch\nVersion: 2.13.0\n",
        f"{info}/WHEEL": "Wheel-Version: 1.0\nGenerator: test\nRoot-Is-Purelib: true\nTag: py3-none-any\n",
    }
    files[f"{info}/RECORD"] = "".join(f"{name},,\n" for name in files) + f"{info}/RECORD,,\n"
    with zipfile.ZipFile(directory / "torch-2.13.0-py3-none-any.whl", "w") as wheel:
        for name, text in files.items():
            wheel.writestr(name, text)


def test_real_pip_offline_falls_back_to_the_registry_build(tmp_path, monkeypatch):
    """pip itself, with no index at all and only a public torch 2.13.0 wheel in reach: the lock's +cpu pin fails
    (with pip's real message), the CPU index is out of reach, the relaxed pin installs."""
    wheels = tmp_path / "wheels"
    wheels.mkdir()
    _fake_torch_wheel(wheels)
    requirements = tmp_path / "requirements.txt"
    requirements.write_text("torch==2.13.0\n")
    lock = tmp_path / "requirements.lock"
    lock.write_text("torch==2.13.0+cpu\n")
    target = tmp_path / "site"
    monkeypatch.setenv("PIP_CONFIG_FILE", os.devnull)  # none of this machine's pip.conf, indexes or wheels
    for name in [k for k in os.environ if k.startswith("PIP_") and k != "PIP_CONFIG_FILE"]:
        monkeypatch.delenv(name)
    outputs = []

    def offline(cmd: list[str]) -> tuple[int, str]:
        code, out = inst.run_pip(cmd + ["--no-index", "--find-links", str(wheels), "--target", str(target)])
        outputs.append(out)
        return code, out

    assert inst.install(sys.executable, lock, offline, log=lambda _: None, requirements=requirements) is inst.SOURCES[2]
    assert len(outputs) == 3 and inst.torch_missing(outputs[0])
    assert (target / "torch" / "__init__.py").is_file()
