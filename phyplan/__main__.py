from phyplan.cli import main

raise SystemExit(main())
