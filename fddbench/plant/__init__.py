"""The hydraulic actuator and its aerodynamic load (truth model and nominal model)."""
