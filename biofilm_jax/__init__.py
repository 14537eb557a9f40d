"""biofilm_jax: a differentiable JAX simulator of verticalizing bacterial biofilms."""
