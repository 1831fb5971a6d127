# A unit cube at the origin, normals inward (negative length extrudes above the face).
v c0 =
	p 0 0 0
v c1 =
	p 0 1 0
v c2 =
	p 1 1 0
v c3 =
	p 1 0 0
prism c0 c1 c2 c3 -1
