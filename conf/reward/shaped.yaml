# r = beta1 (D(x_t) - D(x_{t+1})), plus r_cost (beta2, beta3 in config.yaml). SPEC 4.
name: shaped
beta1: 100.0
bias: 0.0
death_is_terminal: false    # death resets the env; the value target bootstraps through it
