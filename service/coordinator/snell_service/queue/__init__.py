"""Tile tasks on Redis: enqueue, lease, reclaim, heartbeat, commit. All state is in Redis."""
