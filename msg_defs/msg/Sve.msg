# One structural volume element (SVE): a rigid sub-structure of the truss.
string id                 # SVE id as in the truss file, e.g. "a"
string type               # "tetrahedron", "pyramid" (the paper's pentahedron), ...
uint32[] strut_ids        # struts that form this SVE
uint32 crew_size          # robots needed to assemble an SVE of this type (from the cell config)
