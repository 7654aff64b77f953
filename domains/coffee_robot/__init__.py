"""The coffee robot (Boutilier, Dearden & Goldszmidt): see ``domain.toml``."""
