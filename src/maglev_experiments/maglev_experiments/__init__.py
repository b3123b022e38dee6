"""The offline closed loop and the experiments on it: the three cores (plant, controller,
amplifiers) composed without ROS, the paper's experiments (`maglev reproduce`) and what goes
beyond them."""
