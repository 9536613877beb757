# r = beta1 x balls eaten this step (Supp. E), plus r_cost (beta2, beta3 in config.yaml). SPEC 4.
name: food
beta1: 1.0
bias: 0.0
death_is_terminal: true     # death is terminal: no bootstrap through it
