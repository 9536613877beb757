# PPO with clipped surrogate, clipped value loss, entropy bonus and KL penalty (SPEC 5).
# The scale (epochs, minibatch_size) comes from the experiment overlay.
hidden: [256, 64]            # policy and value MLPs, each its own
activation: tanh
head_gain: 0.01              # alpha ~= beta ~= 1.69 at the start
gamma: 0.99
lmbda: 0.95
clip_epsilon: 0.3
critic_coeff: 0.5            # c1
clip_value: 10.0
entropy_coeff: 0.001         # c2
kl_coeff: 0.001              # c3
loss_critic_type: l2
lr: 3.0e-4                   # linear to lr_final at the last iteration
lr_final: 1.0e-5
adam_eps: 1.0e-5
max_grad_norm: 0.5
grad_chunk: 10000            # samples per forward/backward in a minibatch (0: all); same maths
