# r = -beta1 D(x_t), plus r_cost (beta2, beta3 in config.yaml). SPEC 4.
name: homeo
beta1: 0.1
bias: 0.0
death_is_terminal: false    # death resets the env; the value target bootstraps through it
