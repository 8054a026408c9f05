"""Studies users run: paper reproduction, alpha^-1 scans, speed-vs-error reports."""
