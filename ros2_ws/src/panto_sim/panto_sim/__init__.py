"""panto_sim: pantograph/catenary simulation (model, nodes, command line)."""
