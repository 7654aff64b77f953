"""Pursuit: a corridor with look-alike objects, one of which chases the agent and one of which
follows the chaser. The smallest domain with a deictic option schema (see ``domain.toml``)."""
