"""Deixis: options and relativized options, deictic option schemas with their pointers, the
pointer dependency types read off the option MDP's network, and the Binder protocol."""
