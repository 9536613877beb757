# r = beta1 (-D(x_t) + b), plus r_cost (beta2, beta3 in config.yaml). SPEC 4.
name: biased
beta1: 1.0
bias: 0.1
death_is_terminal: false    # death resets the env; the value target bootstraps through it
