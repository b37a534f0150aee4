# Tower region 2 (geometry in towerbench.tower)
id: 2
name: region2
