# r = -beta1 at death, else 0, plus r_cost (beta2, beta3 in config.yaml). SPEC 4.
name: cartpole
beta1: 100.0
bias: 0.0
death_is_terminal: true     # death is terminal: no bootstrap through it
