"""The model: variables and the factored state space, CPDs, one 2-TBN per action, the structured
MDP ⟨S, A, ψ, P, R⟩ with its compiled tables (the compiled face), its flat arrays, and its pgmpy face."""
