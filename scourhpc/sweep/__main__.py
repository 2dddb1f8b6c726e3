from scourhpc.sweep.cli import main

raise SystemExit(main())
