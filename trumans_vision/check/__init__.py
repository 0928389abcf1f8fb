"""The visual label checker (see trumans_vision.check.run_check)."""
