"""panto_control: contact-force control of the pantograph/catenary system."""
