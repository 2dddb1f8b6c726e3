from scourhpc.cli import main

raise SystemExit(main())
