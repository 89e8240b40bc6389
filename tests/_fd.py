"""Central finite differences shared by the gradient tests."""


def central_difference(f, args, k, rel_step):
    """d f / d args[k] by central differences with step ``rel_step * args[k]``.

    Truncation error O(step^2), rounding error O(eps_machine |f| / step).
    """
    eps = rel_step * args[k]
    up, dn = list(args), list(args)
    up[k] += eps
    dn[k] -= eps
    return (f(*up) - f(*dn)) / (2 * eps)
