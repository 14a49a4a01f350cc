"""How the robot knows the human's force: a wrist F/T sensor model, a generalized-momentum
observer from joint signals, and sensor faults with the policy that guards against them."""
