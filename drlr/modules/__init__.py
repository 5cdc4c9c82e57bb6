"""Network building blocks: actor and critic factories, the critic ensemble, stacked members,
the tanh-Gaussian head."""
