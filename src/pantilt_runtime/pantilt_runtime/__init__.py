"""How the pantilt nodes run: the low-latency executor and the node main()."""
