"""Central finite differences shared by the gradient tests.

Each has truncation error O(step^2) and rounding error O(eps_machine |f| / step).
"""

import equinox as eqx
import jax.numpy as jnp


def central_difference(f, args, k, rel_step):
    """d f / d args[k] by central differences with step ``rel_step * args[k]``."""
    eps = rel_step * args[k]
    up, dn = list(args), list(args)
    up[k] += eps
    dn[k] -= eps
    return (f(*up) - f(*dn)) / (2 * eps)


def central_difference_at(f, x, step):
    """d f / d x of a function of one argument, by central differences with the absolute
    ``step``."""
    return (f(x + step) - f(x - step)) / (2 * step)


def central_difference_field(f, module, name, rel_step):
    """d f / d module.name (a scalar field of an equinox module) by central differences with
    step ``rel_step * module.name``."""
    v = float(getattr(module, name))
    plus = eqx.tree_at(lambda p: getattr(p, name), module, jnp.asarray(v * (1 + rel_step)))
    minus = eqx.tree_at(lambda p: getattr(p, name), module, jnp.asarray(v * (1 - rel_step)))
    return (f(plus) - f(minus)) / (2 * v * rel_step)
