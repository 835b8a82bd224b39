"""The bundled default animation: a short greeting made by this project (not copied from anyone).

``demo_animation()`` returns a 4-second Animation with a face track and a body track on the same
frames: the face blinks three times, speaks (jaw opening and closing at a syllable rate of about
4 Hz), smiles, turns its head to the left with the eyes leading and nods; the body raises its
right arm and waves from the elbow while the trunk sways slightly.

Every curve is a smooth function of time (raised-cosine ramps and bumps, sines) rounded to
integers, so the result is deterministic.  The story (when the blink, smile, turn and wave
happen) is laid out on a 4-second timeline stretched to ``seconds``; oscillations (syllables, the
wave) keep their real-time rates.  Magnitudes are plausible in the standard's units (FAPU;
1e-5 rad for rotations) and inside the default intra ranges of fba-stream.md §6.3 (QP x range),
e.g. the upper eyelids move down by up to 1000 IRISD units (IRISD = iris diameter / 1024, so
about one iris diameter), the jaw opens by up to about 360 MNS units, the head turns by 0.12 rad
(12000 AU) and the arm is raised by 1.4 rad.
"""

from __future__ import annotations

import numpy as np

from .animation import Animation, BapTrack, FapTrack
from .tables import NUM_BAPS, NUM_FAPS, bap_by_name, fap_by_name

# FAPs and BAPs the demo animates (masked in every frame).
DEMO_FAPS = ("open_jaw", "lower_t_midlip", "stretch_l_cornerlip", "stretch_r_cornerlip",
             "raise_l_cornerlip", "raise_r_cornerlip", "close_t_l_eyelid", "close_t_r_eyelid",
             "close_b_l_eyelid", "close_b_r_eyelid", "yaw_l_eyeball", "yaw_r_eyeball",
             "raise_l_m_eyebrow", "raise_r_m_eyebrow", "lift_l_cheek", "lift_r_cheek",
             "head_pitch", "head_yaw", "head_roll")
DEMO_BAPS = ("r_shoulder_flexion", "r_shoulder_abduct", "r_shoulder_twisting", "r_elbow_flexion",
             "r_wrist_flexion", "vl3_roll", "vt6_roll", "HumanoidRoot_rt_body_turn",
             "HumanoidRoot_rt_body_roll")

_STORY_SECONDS = 4.0


def _ramp(s: np.ndarray, start: float, end: float) -> np.ndarray:
    """0 before ``start``, 1 after ``end``, a raised-cosine in between (continuous slope)."""
    x = np.clip((s - start) / (end - start), 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * x)


def _hold(s: np.ndarray, up: tuple[float, float], down: tuple[float, float]) -> np.ndarray:
    """Ramp up over ``up``, hold at 1, ramp down over ``down``."""
    return _ramp(s, *up) * (1.0 - _ramp(s, *down))


def _bump(s: np.ndarray, centre: float, width: float) -> np.ndarray:
    """A raised-cosine bump of total ``width`` peaking at 1 at ``centre``."""
    x = np.clip((s - centre) / width, -0.5, 0.5)
    return 0.5 + 0.5 * np.cos(2.0 * np.pi * x)


def demo_animation(seconds: float = 4.0, fps: float = 25) -> Animation:
    """The default animation: face and body tracks of ``round(seconds * fps)`` frames
    (frame numbers 0, 1, ...), at ``fps`` frames per second."""
    if not (seconds > 0 and fps > 0):
        raise ValueError("seconds and fps must be positive")
    n = int(round(seconds * fps))
    if n < 1:
        raise ValueError(f"{seconds} s at {fps} fps is less than one frame")
    t = np.arange(n) / float(fps)                 # real time, s
    s = t * (_STORY_SECONDS / seconds)            # story time on the 4-second timeline

    # --- face ---
    blink = _bump(s, 0.7, 0.2) + _bump(s, 2.15, 0.2) + _bump(s, 3.45, 0.2)
    speech_env = _hold(s, (0.25, 0.45), (2.4, 2.7))
    syllables = 0.5 - 0.5 * np.cos(2.0 * np.pi * 4.0 * t)          # jaw opens ~4 times a second
    loudness = 0.75 + 0.25 * np.sin(2.0 * np.pi * 0.9 * t + 0.6)
    jaw = 360.0 * speech_env * syllables * loudness
    smile = _hold(s, (1.0, 1.5), (3.0, 3.6))
    turn = _hold(s, (1.2, 2.0), (2.9, 3.7))                          # head to the left and back
    eyes = _hold(s, (1.05, 1.6), (2.75, 3.4))                        # the eyes lead the head
    nod = np.sin(2.0 * np.pi * 2.0 * t) * _hold(s, (2.0, 2.2), (2.8, 3.0))
    brows = _bump(s, 0.5, 0.6) + 0.6 * smile

    face_curves = {
        "open_jaw": jaw,
        "lower_t_midlip": -0.12 * jaw,                               # upper lip lifts a little
        "stretch_l_cornerlip": 160.0 * smile + 0.08 * jaw,
        "stretch_r_cornerlip": 160.0 * smile + 0.08 * jaw,
        "raise_l_cornerlip": 220.0 * smile,
        "raise_r_cornerlip": 220.0 * smile,
        "close_t_l_eyelid": 1000.0 * blink - 60.0 * smile,
        "close_t_r_eyelid": 1000.0 * blink - 60.0 * smile,
        "close_b_l_eyelid": 180.0 * blink + 120.0 * smile,           # smiling raises the lower lid
        "close_b_r_eyelid": 180.0 * blink + 120.0 * smile,
        "yaw_l_eyeball": 9000.0 * eyes,
        "yaw_r_eyeball": 9000.0 * eyes,
        "raise_l_m_eyebrow": 150.0 * brows,
        "raise_r_m_eyebrow": 150.0 * brows,
        "lift_l_cheek": 200.0 * smile,
        "lift_r_cheek": 200.0 * smile,
        "head_pitch": 5000.0 * nod,
        "head_yaw": 12000.0 * turn,
        "head_roll": 1500.0 * np.sin(np.pi * s / _STORY_SECONDS) * turn,
    }
    face = FapTrack.empty(n, float(fps), "fbacodec-demo")
    for name, curve in face_curves.items():
        k = fap_by_name()[name].fap - 1
        face.mask[:, k] = True
        face.values[:, k] = np.rint(curve).astype(np.int64)
    assert face.mask.shape == (n, NUM_FAPS)

    # --- body ---
    arm = _hold(s, (0.3, 1.1), (3.0, 3.8))                           # raise the right arm
    wave = np.sin(2.0 * np.pi * 2.0 * t) * _hold(s, (1.0, 1.3), (2.7, 3.0))
    sway = np.sin(2.0 * np.pi * s / _STORY_SECONDS)
    body_curves = {
        # signs of models.md §3.3 (Greta's): forward flexion, right abduction and a normal
        # elbow bend are negative
        "r_shoulder_flexion": -25000.0 * arm,
        "r_shoulder_abduct": -140000.0 * arm,                        # about 80 degrees, outward
        "r_shoulder_twisting": -20000.0 * arm,
        "r_elbow_flexion": -(80000.0 * arm + 30000.0 * wave * arm),  # the wave, from the elbow
        "r_wrist_flexion": 12000.0 * wave,
        "vl3_roll": 2500.0 * sway,
        "vt6_roll": 1500.0 * sway,
        "HumanoidRoot_rt_body_turn": 4000.0 * sway,
        "HumanoidRoot_rt_body_roll": -2000.0 * arm,                  # lean away from the raised arm
    }
    body = BapTrack.empty(n, float(fps), "fbacodec-demo")
    for name, curve in body_curves.items():
        k = bap_by_name()[name].bap - 1
        body.mask[:, k] = True
        body.values[:, k] = np.rint(curve).astype(np.int64)
    assert body.mask.shape == (n, NUM_BAPS)
    return Animation(face=face, body=body,
                     info={"source": "fbacodec.demo", "seconds": seconds, "fps": fps})
