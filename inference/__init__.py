"""Reasoning over fmdp models: projected likelihoods, factored Bayesian weight posteriors (eq. 3),
binders (Bayesian, instructed) and identification.  Imports flow one way: fmdp ← inference ← domains.
"""
