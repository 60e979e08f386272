from gelloforce.app.cli import main

raise SystemExit(main())
