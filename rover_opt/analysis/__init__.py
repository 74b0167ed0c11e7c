"""What a given rover does on a given ground: inverse and forward dynamics, the friction it
needs (μ_req, optimal and equal torques), the highest step it climbs, and the states at one
position."""
