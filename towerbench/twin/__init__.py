"""Digital twin: as-built tower, simulated scans, registration, and simulated execution."""
