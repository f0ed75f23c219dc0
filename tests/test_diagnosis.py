"""The diagnosis filter (impaired_loco/diagnosis.py) the policy node and the evaluation run."""

import numpy as np

from impaired_loco.diagnosis import DiagnosisConfig, DiagnosisFilter


def test_diagnosis_filter_holds_steady_through_flicker_and_follows_a_real_change():

    filt = DiagnosisFilter(13, num_envs=1, cfg=DiagnosisConfig(tau_s=0.1, hold_s=0.1, confidence=0.6))
    normal, knee = np.eye(13)[0], np.eye(13)[3]
    out = [int(filt.update(knee if t % 10 == 5 else normal)[0]) for t in range(100)]  # one-step flickers
    assert set(out) == {0}
    out = [int(filt.update(knee)[0]) for _ in range(30)]
    assert out[-1] == 3 and out.index(3) <= 10  # 0.2 s at 50 Hz
    out = [int(filt.update(normal)[0]) for _ in range(30)]
    assert out[-1] == 0
    unsure = np.full(13, 0.5 / 12)
    unsure[3] = 0.5
    filt.reset()
    assert {int(filt.update(unsure)[0]) for _ in range(50)} == {0}  # never confident enough to name the knee
