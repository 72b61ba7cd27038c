from ers_cli.main import main

raise SystemExit(main())
