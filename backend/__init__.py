"""AILP Teach: teach a simulated robot by demonstrations and preferences."""
