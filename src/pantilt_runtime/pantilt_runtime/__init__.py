"""How the pantilt nodes run (the low-latency executor, the node main()) and what every package shares."""
