"""The deictic game (Korupolu & Ravindran §3.3; Ravindran, Barto & Mathew 2007): ``domain.toml``
(the game world, with the schema) and ``option.toml`` (the option MDP)."""

ENV_ID = "fmdp/DeicticGame-v0"  # its Gymnasium id (registered by domains.register)
