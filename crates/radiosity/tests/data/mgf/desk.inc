# One desk: a 1 x 0.6 x 0.75 box and a conical lamp shade above it.
m wood =
	c
		cxy 0.42 0.38
	rd 0.4
v d0 =
	p 0 0 0.75
v d1 =
	p 1 0 0.75
v d2 =
	p 1 0.6 0.75
v d3 =
	p 0 0.6 0.75
v lamp =
	p 0.5 0.3 1.5
prism d0 d1 d2 d3 0.75
v shade =
	p 0.5 0.3 1.3
cone lamp 0 shade 0.2
