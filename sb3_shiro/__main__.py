from sb3_shiro.cli import main

raise SystemExit(main())
