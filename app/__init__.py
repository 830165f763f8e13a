"""shapeservo application: the control loop, the experiment runner, the CLI (and the UI)."""
