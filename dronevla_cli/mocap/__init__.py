"""Motion capture as the autopilot's position source: read poses, map the room to the world, forward them."""
