"""Writers of test data for the tests and the benches, apart from the simulator and the product:
run folders synthesised from the plant (`synth`) and a run written in the old rig's formats
(`legacy_export`)."""
