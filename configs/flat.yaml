name: flat
features: []
route: {start: -0.5, end: 0.5}
