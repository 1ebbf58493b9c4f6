"""The tests' synthetic run folders: plc_sim.synth's, under the name the tests have always used."""

from plc_sim.synth import drift_ratio, synthesize_run

__all__ = ["drift_ratio", "synthesize_run"]
