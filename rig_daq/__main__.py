from rig_daq.cli.main import main

raise SystemExit(main())
