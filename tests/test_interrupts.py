"""Ctrl-C in the terminal stops the simulated rig safely, in every phase.

rig_testdata.interrupts signals `rig-daq run --sim` as a terminal does (the whole process group;
the simulator's processes have a session of their own) at a random moment of each phase. On a busy
machine: `python bench/interrupts.py` runs 20 such drills next to a CPU burner on every core and
prints the tally (the suite's other worker is this module's load: a burner here slowed it for the
whole module).
"""

import random

import pytest

from rig_testdata.interrupts import PHASES, SAFE_STOP, interrupt


@pytest.mark.parametrize("phase", PHASES)
def test_ctrl_c_in_every_phase_ends_in_the_safe_state(tmp_path, phase):
    drill = interrupt(tmp_path, phase, random.Random(phase), twice=phase == "braking")
    assert drill.ok, (drill.returncode, drill.ending, drill.stderr[-2000:])
    assert drill.hit == phase and drill.confirmed, drill.ending
    assert drill.ending[-4:] == [*SAFE_STOP, "aborted"]
    # acted on between two exchanges, at a whole second of the loop, not wherever the signal landed
    assert drill.at_t_s == round(drill.at_t_s), drill.at_t_s
    if phase == "braking":   # a second Ctrl-C during the safe stop is answered, and the stop goes on
        assert "the safe stop is in progress" in drill.stderr
