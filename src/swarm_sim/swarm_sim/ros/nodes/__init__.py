"""The simulator, PID, noise relay, metrics and controller-base nodes (one ``ros2 run`` each)."""
