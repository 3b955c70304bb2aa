"""padlc: compile a story's path description (PADL) into planned paths (PCAL) and animation."""
