"""The REST API by area: each module adds its routes to the app, over the service's shared parts (`Service`)."""
