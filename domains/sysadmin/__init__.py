"""SysAdmin (Guestrin, Koller, Parr & Venkataraman, JAIR 2003): see ``domain.toml``."""
