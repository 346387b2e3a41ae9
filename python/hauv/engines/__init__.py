"""The engines: one run (`simulation`), Monte Carlo studies (`montecarlo`), capability
envelopes (`capability`) and switching-gain design (`design`)."""
