from pvfx_mcp.cli import main

raise SystemExit(main())
