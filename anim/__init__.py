"""Animation: timeline (keys, interpolation), driver (frame loop), video and progress output."""
