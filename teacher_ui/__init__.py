"""``ailp teleop``: record demonstrations by tele-operating a task in a browser (viser)."""
